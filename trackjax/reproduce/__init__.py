"""``trackjax reproduce``: the report writers of the seed-paper reproductions.

One module per study, named as its computation in trackjax/papers/: ``write(res, outdir)``
turns the result dict of ``trackjax.papers.<study>.run`` into docs/<study>*.md, the results
JSON (trackjax._io.write_json) and the figures. Imported only by trackjax/cli/ and
scripts; the library never imports this package.
"""
