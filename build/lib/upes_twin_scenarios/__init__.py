"""The bundled scenarios, shipped inside the installed package as upes_twin_scenarios."""
