"""The stability panel: the thermal drift study on the bench."""
