"""The paper study: its preset (the scenario, claims C1-C6, figures and report text of
Ertugrul & Kaynak 2000, :mod:`nsmc.studies.paper.preset`), ``nsmc reproduce``, the open
points (``nsmc study``) and the claims study (``nsmc claims-study``)."""
