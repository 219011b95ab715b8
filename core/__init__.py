"""The bottom layer every other imports: the error tree, the artifact types and their byte codecs."""
