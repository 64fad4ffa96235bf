description: The nominal robot, exactly the controller's model. Nothing is changed.
