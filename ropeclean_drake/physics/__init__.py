"""The cleaning unit's physics: kinematics (Sec. 3.1), virtual-work dynamics (Sec. 3.2), the
multibody plant, the drives' position loop, the load cells and IR sensors, the brush and the wall's
disturbances (Sec. 5.1). Numbers come from ``model/``; nothing here knows of a controller."""
