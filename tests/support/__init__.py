"""What the tests share, so that no test module imports another.

- :mod:`tests.support.machine`: tools a test needs from the machine (``need``, Chromium, node).
- :mod:`tests.support.cli`: ``exo-ilc`` run in this process or as the console script.
- :mod:`tests.support.outputs`: the fixtures of the commands that write an output folder.
- :mod:`tests.support.sessions`: the session factory, synthetic and plant trials.
- :mod:`tests.support.serving`: a session server process, its inbox, its sockets.
- :mod:`tests.support.browser`: headless Chromium (screenshots, DOM, DevTools protocol).
- :mod:`tests.support.robots`: the URDFs the tests load.
"""
