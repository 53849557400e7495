"""The application: job files (``job``), the pipeline of stages (``pipeline``), the ways of
making a setpoint table (``candidates``), comparison strategies (``compare``), files
(``export``), figures (``plots``), studies (``study``), the paper reproduction (``paper``) and
the command line (``cli``).
"""
