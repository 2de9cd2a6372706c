"""The grainsim application: command line and jobs."""
