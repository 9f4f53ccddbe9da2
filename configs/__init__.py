"""The bundled configuration files, one folder per kind (aircraft, companion, ...): installed as the
package ``saos_companion.configs`` and found with ``importlib.resources`` (``saos_companion.bundled``)."""
