"""The MAVLink mission protocol, ground-station side: ``transfer`` (upload, download, clear over a
``Link``), the two state machines it runs (``upload.Upload``: the vehicle pulls, we answer;
``download.Download``: we pull) and what they share (``common``: results, settings, quirks, the
resend timer). The verified upload built on it is ``missionplan.vehicle.verified_upload``.
"""
