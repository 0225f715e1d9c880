"""The fluid's boundaries, one module per boundary model (docs/sph.md, "Schemes").

* :mod:`.force_fields` -- surface force fields on polylines, the paper's eq. 7-8 (scheme
  ``paper``; the open surfaces, and walls not on a side of the box, in every scheme).
* :mod:`.surfaces` -- the force-field surfaces as the fluid sees them: binning, the
  particle-surface interaction, the nodal forces and their linearisation.
* :mod:`.dummy` -- dummy particles (Adami, Hu & Adams 2012): their pressure, density and
  no-slip velocity from the fluid, and the dummy-fluid pair terms; used by
  :mod:`.dummy_solids` (``solid_model: dummy``: the server's closed bodies) and
  :mod:`.dummy_walls` (``wall_model: dummy``: layers beyond the box's walls).
* :mod:`.mirror` -- no slip at mirror points (``no_slip: mirror``) for dummy solids.
* :mod:`.group` -- mixed walls (``wall_model: auto``): several force-field surfaces as one.
* :mod:`.traction` -- the viscous traction the Morris term misses (``traction_correction``).
* :mod:`.common` -- polygon geometry shared by them.
"""
