"""The pure control core: no I/O, the same code for the real-time loop, the SITL and the sweep.

Modules, in the order a step uses them: ``frames`` (attitude conventions), ``filters``
(Butterworth), ``aero`` (lift/drag model), ``effectiveness`` (G matrices), ``allocation`` (bounded
WLS), ``presets`` (the paper's configurations), ``indi`` (the outer loop that ties them together).
``backend`` lets every function run on Python floats (one aircraft, real time) or on numpy arrays
(a batch), from one source.
"""
