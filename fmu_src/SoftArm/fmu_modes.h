/*
 * fmu_modes.h - the modes of the call-sequence state machine and, for every
 * FMI 2.0 and FMI 3.0 function, the set of modes it may be called in
 * (MASK_<function name>).  Included by fmu_instance.h; the adapters
 * fmi2Functions.c and fmi3Functions.c look the masks up by function name
 * (their BEGIN macro).  FMI 2.0 calls the Step Mode of Co-Simulation
 * "StepComplete".
 */
#ifndef SOFTARM_FMU_MODES_H
#define SOFTARM_FMU_MODES_H

/* Modes (bit flags, for masks). */
enum {
    SA_INSTANTIATED = 1u << 0,
    SA_INIT_MODE = 1u << 1,
    SA_EVENT_MODE = 1u << 2,
    SA_CONT_MODE = 1u << 3,
    SA_STEP_MODE = 1u << 4,
    SA_TERMINATED = 1u << 5,
    SA_ERROR_MODE = 1u << 6
};
#define SA_ANY_MODE 0x7Fu

/* Getting values: after instantiation, until the instance is freed. */
#define SA_MASK_GET (SA_INIT_MODE | SA_EVENT_MODE | SA_CONT_MODE | SA_STEP_MODE | SA_TERMINATED | SA_ERROR_MODE)
/* Setting values: until terminated (what may be set in which mode is
 * decided per variable, fmu_instance.c). */
#define SA_MASK_SET (SA_INSTANTIATED | SA_INIT_MODE | SA_EVENT_MODE | SA_CONT_MODE | SA_STEP_MODE)

/* FMI 2.0 */
#define MASK_fmi2SetDebugLogging SA_ANY_MODE
#define MASK_fmi2SetupExperiment SA_INSTANTIATED
#define MASK_fmi2EnterInitializationMode SA_INSTANTIATED
#define MASK_fmi2ExitInitializationMode SA_INIT_MODE
#define MASK_fmi2Terminate (SA_EVENT_MODE | SA_CONT_MODE | SA_STEP_MODE)
#define MASK_fmi2Reset SA_ANY_MODE
#define MASK_fmi2GetReal SA_MASK_GET
#define MASK_fmi2GetInteger SA_MASK_GET
#define MASK_fmi2GetBoolean SA_MASK_GET
#define MASK_fmi2GetString SA_MASK_GET
#define MASK_fmi2SetReal SA_MASK_SET
#define MASK_fmi2SetInteger SA_MASK_SET
#define MASK_fmi2SetBoolean SA_MASK_SET
#define MASK_fmi2SetString SA_MASK_SET
#define MASK_fmi2GetFMUstate SA_ANY_MODE
#define MASK_fmi2SetFMUstate SA_ANY_MODE
#define MASK_fmi2FreeFMUstate SA_ANY_MODE
#define MASK_fmi2SerializedFMUstateSize SA_ANY_MODE
#define MASK_fmi2SerializeFMUstate SA_ANY_MODE
#define MASK_fmi2DeSerializeFMUstate SA_ANY_MODE
#define MASK_fmi2GetDirectionalDerivative SA_MASK_GET
#define MASK_fmi2EnterEventMode (SA_EVENT_MODE | SA_CONT_MODE)
#define MASK_fmi2NewDiscreteStates SA_EVENT_MODE
#define MASK_fmi2EnterContinuousTimeMode SA_EVENT_MODE
#define MASK_fmi2CompletedIntegratorStep SA_CONT_MODE
#define MASK_fmi2SetTime (SA_EVENT_MODE | SA_CONT_MODE)
#define MASK_fmi2SetContinuousStates (SA_EVENT_MODE | SA_CONT_MODE)
#define MASK_fmi2GetDerivatives (SA_INIT_MODE | SA_EVENT_MODE | SA_CONT_MODE | SA_TERMINATED | SA_ERROR_MODE)
#define MASK_fmi2GetEventIndicators (SA_INIT_MODE | SA_EVENT_MODE | SA_CONT_MODE | SA_TERMINATED | SA_ERROR_MODE)
#define MASK_fmi2GetContinuousStates (SA_INIT_MODE | SA_EVENT_MODE | SA_CONT_MODE | SA_TERMINATED | SA_ERROR_MODE)
#define MASK_fmi2GetNominalsOfContinuousStates (SA_INSTANTIATED | SA_INIT_MODE | SA_EVENT_MODE | SA_CONT_MODE | SA_TERMINATED | SA_ERROR_MODE)
#define MASK_fmi2SetRealInputDerivatives (SA_INSTANTIATED | SA_INIT_MODE | SA_STEP_MODE)
#define MASK_fmi2GetRealOutputDerivatives (SA_STEP_MODE | SA_TERMINATED | SA_ERROR_MODE)
#define MASK_fmi2DoStep SA_STEP_MODE
#define MASK_fmi2CancelStep SA_STEP_MODE
#define MASK_fmi2GetStatus (SA_STEP_MODE | SA_TERMINATED | SA_ERROR_MODE)
#define MASK_fmi2GetRealStatus (SA_STEP_MODE | SA_TERMINATED | SA_ERROR_MODE)
#define MASK_fmi2GetIntegerStatus (SA_STEP_MODE | SA_TERMINATED | SA_ERROR_MODE)
#define MASK_fmi2GetBooleanStatus (SA_STEP_MODE | SA_TERMINATED | SA_ERROR_MODE)
#define MASK_fmi2GetStringStatus (SA_STEP_MODE | SA_TERMINATED | SA_ERROR_MODE)

/* FMI 3.0 */
#define MASK_fmi3SetDebugLogging SA_ANY_MODE
#define MASK_fmi3EnterInitializationMode SA_INSTANTIATED
#define MASK_fmi3ExitInitializationMode SA_INIT_MODE
#define MASK_fmi3EnterEventMode (SA_CONT_MODE | SA_STEP_MODE)
#define MASK_fmi3Terminate (SA_EVENT_MODE | SA_CONT_MODE | SA_STEP_MODE)
#define MASK_fmi3Reset SA_ANY_MODE
#define MASK_fmi3GetFloat64 SA_MASK_GET
#define MASK_fmi3SetFloat64 SA_MASK_SET
#define MASK_fmi3GetBoolean SA_MASK_GET
#define MASK_fmi3SetBoolean SA_MASK_SET
#define MASK_fmi3GetBinary SA_MASK_GET
#define MASK_fmi3SetBinary SA_MASK_SET
#define MASK_fmi3GetFMUState SA_ANY_MODE
#define MASK_fmi3SetFMUState SA_ANY_MODE
#define MASK_fmi3FreeFMUState SA_ANY_MODE
#define MASK_fmi3SerializedFMUStateSize SA_ANY_MODE
#define MASK_fmi3SerializeFMUState SA_ANY_MODE
#define MASK_fmi3DeserializeFMUState SA_ANY_MODE
#define MASK_fmi3GetDirectionalDerivative SA_MASK_GET
#define MASK_fmi3GetAdjointDerivative SA_MASK_GET
#define MASK_fmi3EvaluateDiscreteStates (SA_EVENT_MODE | SA_CONT_MODE | SA_STEP_MODE)
#define MASK_fmi3UpdateDiscreteStates SA_EVENT_MODE
#define MASK_fmi3EnterContinuousTimeMode SA_EVENT_MODE
#define MASK_fmi3CompletedIntegratorStep SA_CONT_MODE
#define MASK_fmi3SetTime (SA_EVENT_MODE | SA_CONT_MODE)
#define MASK_fmi3SetContinuousStates (SA_EVENT_MODE | SA_CONT_MODE)
#define MASK_fmi3GetContinuousStateDerivatives (SA_INIT_MODE | SA_EVENT_MODE | SA_CONT_MODE | SA_TERMINATED | SA_ERROR_MODE)
#define MASK_fmi3GetEventIndicators (SA_INIT_MODE | SA_EVENT_MODE | SA_CONT_MODE | SA_TERMINATED | SA_ERROR_MODE)
#define MASK_fmi3GetContinuousStates (SA_INIT_MODE | SA_EVENT_MODE | SA_CONT_MODE | SA_TERMINATED | SA_ERROR_MODE)
#define MASK_fmi3GetNominalsOfContinuousStates (SA_INSTANTIATED | SA_INIT_MODE | SA_EVENT_MODE | SA_CONT_MODE | SA_TERMINATED | SA_ERROR_MODE)
#define MASK_fmi3GetNumberOfEventIndicators SA_ANY_MODE
#define MASK_fmi3GetNumberOfContinuousStates SA_ANY_MODE
#define MASK_fmi3EnterStepMode SA_EVENT_MODE
#define MASK_fmi3DoStep SA_STEP_MODE
#define MASK_fmi3GetFloat32 SA_MASK_GET
#define MASK_fmi3SetFloat32 SA_MASK_SET
#define MASK_fmi3GetInt8 SA_MASK_GET
#define MASK_fmi3SetInt8 SA_MASK_SET
#define MASK_fmi3GetUInt8 SA_MASK_GET
#define MASK_fmi3SetUInt8 SA_MASK_SET
#define MASK_fmi3GetInt16 SA_MASK_GET
#define MASK_fmi3SetInt16 SA_MASK_SET
#define MASK_fmi3GetUInt16 SA_MASK_GET
#define MASK_fmi3SetUInt16 SA_MASK_SET
#define MASK_fmi3GetInt32 SA_MASK_GET
#define MASK_fmi3SetInt32 SA_MASK_SET
#define MASK_fmi3GetUInt32 SA_MASK_GET
#define MASK_fmi3SetUInt32 SA_MASK_SET
#define MASK_fmi3GetInt64 SA_MASK_GET
#define MASK_fmi3SetInt64 SA_MASK_SET
#define MASK_fmi3GetUInt64 SA_MASK_GET
#define MASK_fmi3SetUInt64 SA_MASK_SET
#define MASK_fmi3GetString SA_MASK_GET
#define MASK_fmi3SetString SA_MASK_SET

#endif /* SOFTARM_FMU_MODES_H */
