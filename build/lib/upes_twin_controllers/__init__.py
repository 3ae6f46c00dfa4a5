"""Built-in force controllers for one UPES joint, registered as ``upes_twin.controllers`` plugins.

``ipsmc_leso`` (the paper's IPSMC-LESO, Section 4.2, with the massless proxy solved implicitly),
``psmc`` (Kikuuwe 2010's proxy-based sliding mode control), ``pid`` (Table 7 in NI LabVIEW's
convention) and ``adrc`` (Gao 2003's linear ADRC); ``leso`` holds the shared exact-ZOH observer.
Each depends on the controller interface (``upes_twin.control.controller``) only.
"""
