"""The compensation preview panel: a scene compensated upstream, shown, grabbed and measured."""
