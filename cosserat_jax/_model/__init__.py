"""The model: cross-sections, the reference rod, the 3-D material, the inhomogeneous energy
``Psi`` and its constants, the director inertias, element kinematics and the strain energy.
Imports only `_misc` and `_custom_types`."""
