"""The optimal control problem: what it is (``min_time``), how it is transcribed
(``transcription``, ``stagewise``; ``build`` makes and caches the NLP of a structure), its
initial guess (``guess``), solving (``solve``) and the dense check of a solution (``verify``).

Imports ``models`` and ``ocp.profile`` (for the ``Trajectory`` type), never ``ocp.app``.
"""
