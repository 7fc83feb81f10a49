"""The command line: one module per subcommand (``register`` its options,
``run`` it), each parsing options and calling the layers below; shared option
parsers in :mod:`._args`.

May import: core, tiling, light, water, model, io, formats, gl, transport, bake,
mapping, pool, scenes, exports.
"""
