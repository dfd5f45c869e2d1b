/*
 * The part of CPython's C API that the runtime uses, resolved at run time.
 *
 * The runtime has no link-time dependency on any libpython: python_loader.c
 * finds a Python (or the host's own), loads its libpython and fills the
 * table `mastsway_py` with dlsym. Only functions of the stable ABI whose
 * signatures are the same in CPython 3.10 to 3.13 are used, and no object
 * layout: reference counts go through Py_IncRef/Py_DecRef, type checks
 * through the functions' own errors. The macros below keep CPython's names,
 * so the code in mastsway_fmi2.c reads as ordinary C API code.
 */
#ifndef MASTSWAY_PYTHON_API_H
#define MASTSWAY_PYTHON_API_H

#include <stddef.h>
#include <sys/types.h>
#include <wchar.h>

typedef struct _object PyObject;
typedef ssize_t Py_ssize_t;
typedef struct _ts PyThreadState;
typedef enum { PyGILState_LOCKED, PyGILState_UNLOCKED } PyGILState_STATE;

/* X(return type, name, parameter list): every function the runtime calls. */
#define MASTSWAY_PY_FUNCTIONS(X)                                                             \
    X(int, Py_IsInitialized, (void))                                                         \
    X(void, Py_InitializeEx, (int))                                                          \
    X(void, Py_SetProgramName, (const wchar_t *))                                            \
    X(wchar_t *, Py_DecodeLocale, (const char *, size_t *))                                  \
    X(const char *, Py_GetVersion, (void))                                                   \
    X(PyThreadState *, PyEval_SaveThread, (void))                                            \
    X(PyGILState_STATE, PyGILState_Ensure, (void))                                           \
    X(void, PyGILState_Release, (PyGILState_STATE))                                          \
    X(void, Py_IncRef, (PyObject *))                                                         \
    X(void, Py_DecRef, (PyObject *))                                                         \
    X(PyObject *, PyErr_Occurred, (void))                                                    \
    X(void, PyErr_Clear, (void))                                                             \
    X(void, PyErr_Fetch, (PyObject **, PyObject **, PyObject **))                            \
    X(void, PyErr_NormalizeException, (PyObject **, PyObject **, PyObject **))               \
    X(PyObject *, PyObject_GetAttrString, (PyObject *, const char *))                        \
    X(int, PyObject_HasAttrString, (PyObject *, const char *))                               \
    X(PyObject *, PyObject_Str, (PyObject *))                                                \
    X(int, PyObject_IsTrue, (PyObject *))                                                    \
    X(PyObject *, PyObject_Call, (PyObject *, PyObject *, PyObject *))                       \
    X(PyObject *, PyObject_CallMethod, (PyObject *, const char *, const char *, ...))        \
    X(PyObject *, PyObject_CallMethodObjArgs, (PyObject *, PyObject *, ...))                 \
    X(PyObject *, PyObject_GetAttr, (PyObject *, PyObject *))                                \
    X(PyObject *, Py_BuildValue, (const char *, ...))                                        \
    X(PyObject *, PyImport_ImportModule, (const char *))                                     \
    X(PyObject *, PySys_GetObject, (const char *))                                           \
    X(long, PyLong_AsLong, (PyObject *))                                                     \
    X(PyObject *, PyLong_FromLong, (long))                                                   \
    X(PyObject *, PyLong_FromUnsignedLong, (unsigned long))                                  \
    X(void *, PyLong_AsVoidPtr, (PyObject *))                                                \
    X(double, PyFloat_AsDouble, (PyObject *))                                                \
    X(PyObject *, PyFloat_FromDouble, (double))                                              \
    X(PyObject *, PyBool_FromLong, (long))                                                   \
    X(const char *, PyUnicode_AsUTF8, (PyObject *))                                          \
    X(PyObject *, PyUnicode_FromString, (const char *))                                      \
    X(PyObject *, PyUnicode_DecodeUTF8, (const char *, Py_ssize_t, const char *))            \
    X(PyObject *, PyTuple_New, (Py_ssize_t))                                                 \
    X(PyObject *, PyList_New, (Py_ssize_t))                                                  \
    X(Py_ssize_t, PyList_Size, (PyObject *))                                                 \
    X(PyObject *, PyList_GetItem, (PyObject *, Py_ssize_t))                                  \
    X(int, PyList_SetItem, (PyObject *, Py_ssize_t, PyObject *))                             \
    X(int, PyList_Insert, (PyObject *, Py_ssize_t, PyObject *))                              \
    X(int, PyList_SetSlice, (PyObject *, Py_ssize_t, Py_ssize_t, PyObject *))                \
    X(PyObject *, PySequence_List, (PyObject *))                                             \
    X(int, PySequence_Contains, (PyObject *, PyObject *))                                    \
    X(PyObject *, PyBytes_FromStringAndSize, (const char *, Py_ssize_t))                     \
    X(Py_ssize_t, PyBytes_Size, (PyObject *))                                                \
    X(char *, PyBytes_AsString, (PyObject *))

/* X(name): objects the runtime refers to (dlsym gives their address). */
#define MASTSWAY_PY_OBJECTS(X) X(_Py_NoneStruct)

#define MASTSWAY_PY_FIELD(ret, name, params) ret(*name) params;
#define MASTSWAY_PY_OBJECT_FIELD(name) PyObject *name;
typedef struct {
    MASTSWAY_PY_FUNCTIONS(MASTSWAY_PY_FIELD)
    MASTSWAY_PY_OBJECTS(MASTSWAY_PY_OBJECT_FIELD)
} MastswayPythonApi;
#undef MASTSWAY_PY_FIELD
#undef MASTSWAY_PY_OBJECT_FIELD

/* Filled by mastsway_python_start (python_loader.c). */
extern MastswayPythonApi mastsway_py;

/* Make a Python usable in this process: the host's own if it is a Python
 * process, else the first usable candidate (MASTSWAY_FMU_PYTHON, the
 * environment recorded in <resources>/mastsway_python.txt, python3 on PATH).
 * Returns 0 on success. `report` receives, on failure, every candidate tried
 * and why it was refused; on success, which Python was started and any
 * candidate refused before it (empty if none was). Call once, under a lock. */
int mastsway_python_start(const char *resources, char *report, size_t n_report,
                          int *refused_any);

#ifndef MASTSWAY_PYTHON_LOADER /* the loader fills the table by its field names */
/* CPython's names, mapped onto the table. */
#define Py_IsInitialized (mastsway_py.Py_IsInitialized)
#define PyEval_SaveThread (mastsway_py.PyEval_SaveThread)
#define PyGILState_Ensure (mastsway_py.PyGILState_Ensure)
#define PyGILState_Release (mastsway_py.PyGILState_Release)
#define Py_IncRef (mastsway_py.Py_IncRef)
#define Py_DecRef (mastsway_py.Py_DecRef)
#define PyErr_Occurred (mastsway_py.PyErr_Occurred)
#define PyErr_Clear (mastsway_py.PyErr_Clear)
#define PyErr_Fetch (mastsway_py.PyErr_Fetch)
#define PyErr_NormalizeException (mastsway_py.PyErr_NormalizeException)
#define PyObject_GetAttrString (mastsway_py.PyObject_GetAttrString)
#define PyObject_HasAttrString (mastsway_py.PyObject_HasAttrString)
#define PyObject_Str (mastsway_py.PyObject_Str)
#define PyObject_IsTrue (mastsway_py.PyObject_IsTrue)
#define PyObject_Call (mastsway_py.PyObject_Call)
#define PyObject_CallMethod (mastsway_py.PyObject_CallMethod)
#define PyObject_CallMethodObjArgs (mastsway_py.PyObject_CallMethodObjArgs)
#define PyObject_GetAttr (mastsway_py.PyObject_GetAttr)
#define Py_BuildValue (mastsway_py.Py_BuildValue)
#define PyImport_ImportModule (mastsway_py.PyImport_ImportModule)
#define PySys_GetObject (mastsway_py.PySys_GetObject)
#define PyLong_AsLong (mastsway_py.PyLong_AsLong)
#define PyLong_FromLong (mastsway_py.PyLong_FromLong)
#define PyLong_FromUnsignedLong (mastsway_py.PyLong_FromUnsignedLong)
#define PyLong_AsVoidPtr (mastsway_py.PyLong_AsVoidPtr)
#define PyFloat_AsDouble (mastsway_py.PyFloat_AsDouble)
#define PyFloat_FromDouble (mastsway_py.PyFloat_FromDouble)
#define PyBool_FromLong (mastsway_py.PyBool_FromLong)
#define PyUnicode_AsUTF8 (mastsway_py.PyUnicode_AsUTF8)
#define PyUnicode_FromString (mastsway_py.PyUnicode_FromString)
#define PyUnicode_DecodeUTF8 (mastsway_py.PyUnicode_DecodeUTF8)
#define PyTuple_New (mastsway_py.PyTuple_New)
#define PyList_New (mastsway_py.PyList_New)
#define PyList_Size (mastsway_py.PyList_Size)
#define PyList_GetItem (mastsway_py.PyList_GetItem)
#define PyList_SetItem (mastsway_py.PyList_SetItem)
#define PyList_Insert (mastsway_py.PyList_Insert)
#define PyList_SetSlice (mastsway_py.PyList_SetSlice)
#define PySequence_List (mastsway_py.PySequence_List)
#define PySequence_Contains (mastsway_py.PySequence_Contains)
#define PyBytes_FromStringAndSize (mastsway_py.PyBytes_FromStringAndSize)
#define PyBytes_Size (mastsway_py.PyBytes_Size)
#define PyBytes_AsString (mastsway_py.PyBytes_AsString)
#define Py_None (mastsway_py._Py_NoneStruct)

/* Reference counting through functions (no object layout in this code). */
#define Py_INCREF(o) Py_IncRef((PyObject *)(o))
#define Py_DECREF(o) Py_DecRef((PyObject *)(o))
#define Py_XDECREF(o) Py_DecRef((PyObject *)(o)) /* Py_DecRef accepts NULL */
#define Py_CLEAR(o)                                                                           \
    do {                                                                                      \
        PyObject *mastsway_tmp_ = (PyObject *)(o);                                            \
        (o) = NULL;                                                                           \
        Py_DecRef(mastsway_tmp_);                                                             \
    } while (0)
#define Py_SETREF(o, v)                                                                       \
    do {                                                                                      \
        PyObject *mastsway_tmp_ = (PyObject *)(o);                                            \
        (o) = (v);                                                                            \
        Py_DecRef(mastsway_tmp_);                                                             \
    } while (0)
#endif /* MASTSWAY_PYTHON_LOADER */

#endif
