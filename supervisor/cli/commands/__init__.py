"""One module per ``etcnet`` command: ``add_arguments(parser)`` and ``run(args) -> exit code``.

A command module reads its flags into typed values and calls the library; it imports at module
level only what its flags need, the rest inside ``run``.
"""
