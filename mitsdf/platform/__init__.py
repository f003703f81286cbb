"""The platform: what every layer may use and none of mitsdf's own rooms. The LLVM and
variant checks (``llvm``), kernel data (NumPy values into Dr.Jit arrays, ``kernel_data``), XML
properties read and refused by name (``props``), switches held around a caller's work
(``scopes``), and the plugin registry (``registry``, which
loads the plugin layer by name). Imports: Mitsuba, Dr.Jit, NumPy only."""
