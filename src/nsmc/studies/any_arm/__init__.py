"""The any-arm study: the recommended NSMC on every standard arm, a config's arm or a
generated population against its model-free twin (``nsmc any-arm``,
:mod:`nsmc.studies.any_arm.evaluate`, :mod:`nsmc.studies.any_arm.population`), and a
grid of variants of its sizing rule (``nsmc any-arm-study``,
:mod:`nsmc.studies.any_arm.study`)."""
