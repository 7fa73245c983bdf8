"""The keys task (Sünderhauf 2019): graph-level object search on semantic maps, its study and text-MAML on it."""
