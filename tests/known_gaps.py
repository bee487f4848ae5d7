"""Known gaps of what we did not write, named once for the tests that meet them
(docs/safety.md, "Known gaps")."""

import signal

#: how ur_rtde 1.6.5's reconnect thread has killed the runner after a lost RTDE connection:
#: SIGSEGV, and SIGABRT from glibc's heap check ("malloc(): mismatching next->prev_size");
#: seen beside CPU hogs only (about once per full loaded suite run, session 3)
LIBRARY_CRASH = (-signal.SIGSEGV, -signal.SIGABRT)
