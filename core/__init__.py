"""The engine: machines, kinematics, profiles, planner and simulated drives. No web, no threads."""
