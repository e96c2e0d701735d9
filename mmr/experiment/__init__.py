"""The paper's experiment end to end: orchestration (runner), scoring (evaluate), tables (report), plots,
and MCAP recording/replay (recording). See docs/experiment.md."""
