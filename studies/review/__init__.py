"""Review of a recorded session without a World: its timeline index, chunk scan, markers, scene and annotations."""
