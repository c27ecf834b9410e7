"""tsmc-lab: tune a terminal sliding mode controller on robot arms, in the browser."""
