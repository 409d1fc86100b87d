"""Device adapters: one port (`port.DeviceAdapter`), the simulator and the rig links
(serial, UDP; framing in FRAMING.md), and the OpenIGTLink needle pose input."""
