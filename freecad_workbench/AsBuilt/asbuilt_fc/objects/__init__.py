"""Document objects (FeaturePython proxies) and their ``make_*`` functions; headless-safe.

* :mod:`.scan`: ``AsBuilt::Scan``, a scan kept in full float64 precision in an included file,
  shown by a ``Points::Feature`` (float32, decimated for big clouds, global shift in its
  Placement).
* :mod:`.clean`: the kept points of a scan's outlier filters, as a new ``AsBuilt::Scan``.
* :mod:`.normals`: PCA normals of a scan, stored in its cloud file (station or consistent
  orientation).
* :mod:`.rebuild`: ``AsBuilt::Rebuild``, a Part object rebuilt from the NURBS data of its source.
* :mod:`.rebuild_asbuilt`: ``AsBuilt::AsBuiltModel``, the as-built model of a registered scan
  with the design as prior (faces coloured by fit error, the report as JSON).
"""
