"""The lockstep driver: the landing core flown against the simulated world in simulated time.

One of the two thin drivers DESIGN.md names (the other is the vehicle daemon in
:mod:`companion`).  Nothing here runs on the aircraft; it may import the core
(``vision``, ``estimation``, ``guidance``), the simulator (``sitl``), ``config`` and from
``companion`` only the MAVLink-side glue it shares with the daemon (codec, frames, the
flight-record reader).

- :mod:`harness.fly`: one landing in lockstep (``fly``), its result and the thesis figures;
- :mod:`harness.camera`: the lockstep camera (synthetic observations or rendered + detected);
- :mod:`harness.campaign`: N seeds x a grid of scenarios, in processes or on Dask;
- :mod:`harness.report`: the campaign's markdown / PNG report;
- :mod:`harness.demo_plot`: the demo's PNG from sitl's truth log and the daemon's flight record.
"""
