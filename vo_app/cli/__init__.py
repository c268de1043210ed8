"""The commands, the top floor: ``vo-run`` (:mod:`.run`), ``vo-eval`` (:mod:`.evaluate`), ``vo-train``
(:mod:`.train`). Each parses its flags, calls the library, prints; a user's error is one line
``<command>: error: <problem — fix>`` (:func:`vo_core.errors.error_line`) and exit status 2. Nothing
imports these modules.
"""
