"""The application layer: the command line, the demo, the scenarios and the job
runners. Only this layer imports `controllers`, `learning` and `viz`; the engine
(`mjx_compose` outside `app`) imports none of them (tests/test_layers.py)."""
