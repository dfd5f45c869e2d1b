"""What the native-step tests share: the Python slave behind an instance of this
process, calls into it counted, and an FMU's Real value references.

fmpy loads our FMUs in this interpreter, so each instance's slave is a Python object
here; wrapping its methods on the instance counts what the runtime still calls into
Python (a native step calls none of them).
"""

from __future__ import annotations


def slave_object(instance_name: str):
    """The Python slave object behind an instance of this process."""
    import gc

    from pythonfmu import Fmi2Slave

    gc.collect()  # instances freed before: their slaves may wait in reference cycles
    found = [o for o in gc.get_objects()
             if isinstance(o, Fmi2Slave) and o.instance_name == instance_name]
    assert len(found) == 1, found
    return found[0]


def counted(component, methods) -> dict[str, int]:
    """Count the calls into the slave's ``methods`` (wrapped on the instance): method
    name -> calls so far, updated as they come."""
    slave = slave_object(component.name)
    calls = dict.fromkeys(methods, 0)
    for method in methods:
        def wrapped(*args, _method=getattr(slave, method), _name=method):
            calls[_name] += 1
            return _method(*args)
        setattr(slave, method, wrapped)
    return calls


def real_refs(component, causality: str) -> list[int]:
    """Value references of the FMU's Real variables of ``causality``, in its order."""
    return [v.valueReference for v in component.model_description.modelVariables
            if v.causality == causality and v.type == "Real"]
