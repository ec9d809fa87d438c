"""Parameter sets of two electrodes in the roll stand (:mod:`fmu_plant.stand`), as data.

Each set gives the stand parameters that describe the strip; the mill (``M``, ``gap_offset``,
``width``, the gauge and the disturbances) keeps the stand's defaults unless a set names them.
``SOURCES`` says where each value comes from; **assumed** marks a value chosen as typical for the
class of electrode, not taken from a measurement.

The compaction law is that of Meyer, Bockholt, Haselrieder and Kwade, "Characterization of the
calendering process for compaction of electrodes for lithium-ion batteries", J. Mater. Process.
Technol. 249 (2017) 172-178: ``eps(q) = eps_min + (eps_0 - eps_min) exp(-q / gamma_c)`` with the
line load ``q`` in N/mm there (1 N/mm = 1e3 N/m here). Their fits put the compaction resistance
``gamma_c`` in the range of several hundred to above a thousand N/mm and the least porosity near
0.1-0.25 depending on the active material and binder; the values below are in that range but are
**assumed**, not read from their tables.
"""
from __future__ import annotations

GRAPHITE_ANODE = {
    "t_foil": 10e-6,            # copper foil, 10 um
    "coating_thickness": 80e-6,  # per side, as coated and dried
    "eps_0": 0.50,
    "eps_min": 0.18,
    "gamma_c": 1.0e6,           # 1000 N/mm
    "sides": 2.0,
    "rho_solid": 2240.0,        # graphite 2.26 g/cm3 with about 4 % binder and carbon black
}

NMC_CATHODE = {
    "t_foil": 15e-6,            # aluminium foil, 15 um
    "coating_thickness": 70e-6,
    "eps_0": 0.48,
    "eps_min": 0.20,
    "gamma_c": 0.7e6,           # 700 N/mm
    "sides": 2.0,
    "rho_solid": 4400.0,        # NMC 4.7-4.8 g/cm3 with 8 % carbon black and PVDF
}

ELECTRODES = {"graphite": GRAPHITE_ANODE, "nmc": NMC_CATHODE}

SOURCES = {
    "compaction law": "Meyer et al., J. Mater. Process. Technol. 249 (2017) 172-178",
    "t_foil": "typical current collectors: Cu 6-12 um (anode), Al 12-20 um (cathode); assumed",
    "coating_thickness": "assumed: 70-80 um per side, a high-energy cell's coating as dried",
    "eps_0": "assumed: 0.45-0.55 after drying, the usual range before calendering",
    "eps_min": "assumed, in the range of Meyer et al.'s fits (about 0.1-0.25)",
    "gamma_c": "assumed, in the range of Meyer et al.'s fits (several hundred to about 1000 N/mm)",
    "sides": "assumed: coated on both sides, as in cell production",
    "rho_solid": "graphite 2.26 g/cm3, NMC 4.7-4.8 g/cm3 (material data) mixed with binder and "
                 "carbon black by mass; the mix is assumed",
    "M, gap_offset, width": "assumed: a pilot calender of 5 kN/um, 300 mm coated width",
}
