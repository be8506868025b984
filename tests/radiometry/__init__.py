"""Tests of the bench radiometry: display response, emission map, radiometric file."""
