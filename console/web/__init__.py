"""The console in a browser (``armconsole serve``): textual-serve runs the real TUI, one process per tab.

``access`` decides who may open it (loopback, or an access token); ``server`` is the web server and the one
simulated arm it shares with its consoles. Nothing here knows the arm: each tab runs ``armconsole run``, and
the port lock (console/link/port_lock.py) keeps a second tab from driving an arm the first one owns.
"""
