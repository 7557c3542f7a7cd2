"""Control: the pure hybrid force-motion law, differential IK, and the 500 Hz loop."""
