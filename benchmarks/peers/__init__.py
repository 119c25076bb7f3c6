"""Side-by-side benchmarks of mfgait's MF-ES against emukit and BoTorch.

Nothing in ``src/mfgait`` imports this package. The peer libraries come from the optional extra
``pip install -e '.[peers]'``; each adapter imports its library lazily, so ``benchmarks.peers.common``
and the report code work without them.

Modules:
- ``common``: the adapter protocol, unit-cube scaling, timing and the posterior-mean minimizer
  that every peer uses as its recommendation rule;
- ``emukit_miso``: emukit's MultiInformationSourceEntropySearch on its linear multi-fidelity GP (GPy);
- ``botorch_mf``: BoTorch's qMultiFidelityMaxValueEntropy and qMultiFidelityKnowledgeGradient on
  SingleTaskMultiFidelityGP with an inverse-cost utility;
- ``loop``: one optimization run of a peer with mfgait's protocol (initial design, costs, budget, regret);
- ``report``: statistics and the peer section of ``benchmarks/RESULTS.md``;
- ``compare``: the command ``python -m benchmarks.peers.compare``.
"""
