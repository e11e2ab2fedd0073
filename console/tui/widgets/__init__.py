"""The main screen's panels. Each one renders a part of the engine's ArmState and computes nothing about the arm."""
