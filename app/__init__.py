"""The dancecap application: the command line and the Qt desktop app. The only Qt code."""
