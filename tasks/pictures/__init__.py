"""Pictures people look at: detection overlays and contact sheets, the frame over the cloud."""
