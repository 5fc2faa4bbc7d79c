"""One module per ``rvparc`` command: inputs to written results (the command line only parses and
dispatches).
"""
