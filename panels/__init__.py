"""UI only: draw properties and buttons. One ``classes`` tuple per module."""
