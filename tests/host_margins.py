"""Timing margins for tests that run whole trials against the mock on a shared machine.

Issue 12: no test may depend on the machine not stalling for 30-50 ms. The product's
defaults are what a trial on a robot should have: ``sensor_stale`` after 3 silent sensor
periods (30 ms at 100 Hz), the control program ended by the RTDE watchdog after 50 ms
without a command (20 Hz), ``overrun`` after 5 late cycles in a row. Beside two CPU hogs on
this 2-core machine the mock child process's sensor sender left gaps of up to 37 ms and a
sleeping runner woke up to 28.5 ms late (measured, session 3), so a test about something
else (signals, restarts, the twin, sliding) that kept those limits failed now and then
with a correct stop. Such tests run with these margins; the tests *about* those limits
(``test_stall.py``, the fault tests' logical checks, ``test_fuzz_pipeline.py``) check them
against whatever the config says.
"""

#: --set overrides: watchdog 100 ms (the code's floor), sensor silence 150 ms at 100 Hz, 20
#: late cycles in a row. 150 ms because on an idle clean-clone CI machine the mock's sensor
#: went silent for more than 60 ms in the first trial of a fresh mock (twice, cause not found:
#: the runner's loop kept its period; the mock child stalled)
MARGINS = ["robot.watchdog_hz=10", "safety.stale_periods=15", "safety.overrun_cycles=20"]
