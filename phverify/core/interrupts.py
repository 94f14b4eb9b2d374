"""How a run answers Ctrl-C while CasADi builds a solver (phverify.ocp.transcription.interruptible_build).

``EXIT_ON_INTERRUPT`` is set by the command line: the build then runs in a helper thread so that
the main thread answers SIGINT at once, and on Ctrl-C the process exits with 130 immediately
(CasADi's reference counts are not thread-safe, so nothing may unwind around a build that is still
running). Left False (the Python API, notebooks), builds run in the calling thread as before and
Ctrl-C is answered when the build returns."""

EXIT_ON_INTERRUPT = False
MESSAGE = "phverify: interrupted; reports written so far are complete, none is half-written"
