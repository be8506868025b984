"""`retina doctor`: checks a lab machine for a bench profile and says what to fix.

`checkup.run_doctor` runs every check; `report` holds the Check each one returns; `qt` the Qt
platform plugin's libraries (`libraries`, `elf`) and the screens; `devices` USB devices, serial
ports, GenTL producers and OpenCV's backends; `machine` free disk and the clock.
"""
