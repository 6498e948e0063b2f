"""User studies: participants, counterbalanced sessions, NASA-TLX and analyses.

Modules, one concept each:

- ``tlx``: subscales, definitions, pairwise-comparison presentation, validation, scoring
- ``design``: conditions, ``StudyConfig``, Latin-square counterbalancing, participant plans
- ``errors``: error classes (with HTTP status), pseudonymity checks, the ``study_`` SQLite schema
- ``store``: ``StudyStore`` — studies, participants, sessions, blocks, linked demos
- ``forms``: the participant view and atomic TLX submissions
- ``records`` / ``analysis``: raw records, per participant × condition tables, Wilcoxon tests
- ``demo_stats``: smoothness (LDLJ), spread before insertion, duration from arrays
- ``export`` / ``report``: CSV + JSON export, PNG figures and the summary table
- ``synth``: a synthetic study with scripted participants
- ``api``: the FastAPI router (``/api/studies``, pages under ``/study/``)
- ``cli``: ``bimanual study list / synth / export / report``
"""
