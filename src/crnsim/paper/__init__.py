"""The reproduction of one paper, an application of the crnsim library.

Howard, Thornton and Buehrer, "Timely Target Tracking in Cognitive Radar Networks": its
grid and the data behind each figure (:mod:`~crnsim.paper.reproduce`), the claims of its
Results section checked against that data (:mod:`~crnsim.paper.claims`), its figures
(:mod:`~crnsim.paper.figures`) and the report (:mod:`~crnsim.paper.report`).

The library (model, engine, policies, experiments, :mod:`crnsim.tables`,
:mod:`crnsim.plots`) never imports this package; only the command line and this package do.
"""
