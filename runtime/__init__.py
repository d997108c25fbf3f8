"""Process plumbing every layer may use (standard library only): child
processes that end with their parent and start without math thread pools."""
