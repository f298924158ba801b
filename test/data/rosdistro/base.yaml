# Trimmed from ros/rosdistro rosdep/base.yaml at 8468e88ccd523427f9131e39d2af0938f1c298b2:
# the rules of the keys that package.xml declares (scripts/pin_rosdistro.py).
{}
