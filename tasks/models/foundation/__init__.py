"""Foundation-model adapters (Claude, GPT-4o, DALL-E, OpenAI-compatible VLMs, SAM 2, SF3D)."""
