"""The wiping task: directives and levels, the whiteboard and its ink, the scripted operator,
trials at 1 kHz, and their stroke features."""
