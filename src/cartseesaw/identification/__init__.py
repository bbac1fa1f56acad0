"""System identification of the rig: safe excitation experiments and a grey-box fit.

- :mod:`.excitation`: excitation signals (PRBS, chirp, pulse) and :class:`ExcitedController`,
  which adds one to the force command of any stabilising controller.
- :mod:`.data`: recorded runs (``trace.csv``) read and checked for identification.
- :mod:`.fit`: the grey-box fit by simulation error over the simulator's own model.
- :mod:`.rigfile`: fitted rig presets (``fitted.toml``) read and written.

See ``docs/identification.md``.
"""
