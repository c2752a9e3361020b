MODULE SGTM_Server
    ! The SGTM command server: one copy runs in each motion task (T_ROB_L, T_ROB_R). The host writes a trajectory
    ! or a gripper command into the mailbox below through Robot Web Services, then bumps cmd_seq; main runs it and
    ! copies cmd_seq into ack_seq, with err_code 0 or the ERRNO that stopped it. Sequence numbers make the host's
    ! retries safe: a command runs once per cmd_seq (after a stop, the host sets ack_seq to cmd_seq before it
    ! restarts RAPID, so an interrupted command never resumes). If the host's heartbeat stops changing for heartbeat_timeout
    ! seconds the arm stops and stays stopped until the host recovers it (RAPID stop, reset PP, start).
    ! The mailbox is TASK PERS: each motion task has its own (a plain PERS would be one variable for both arms);
    ! only the task list of SyncMoveOn is shared.
    ! force_limit_n > 0 tightens motion supervision for the command (tune_per_n percent per newton, to calibrate
    ! on the robot); a stop by it is reported as 50204, the motion-supervision event.
    TASK PERS num server_version:=3;
    TASK PERS num cmd_seq:=0;
    TASK PERS num ack_seq:=0;
    TASK PERS num cmd_kind:=0;
    TASK PERS num n_pts:=0;
    TASK PERS num err_code:=0;
    TASK PERS num grip_cmd:=0;
    TASK PERS num grip_mm:=0;
    TASK PERS num grip_force:=0;
    TASK PERS num host_heartbeat:=0;
    TASK PERS num heartbeat_timeout:=2;
    TASK PERS num force_limit_n:=0;
    TASK PERS num tune_per_n:=5;
    TASK PERS tooldata sgtm_tcp:=[TRUE,[[0,0,132.5],[1,0,0,0]],[0.262,[7.8,11.9,50.7],[1,0,0,0],0.00022,0.00024,0.00009]];
    PERS tasks sgtm_tasks{2}:=[["T_ROB_L"],["T_ROB_R"]];
    VAR jointtarget traj{64};
    VAR speeddata spd{64};
    VAR zonedata zn{64};
    VAR syncident sgtm_sync_on;
    VAR syncident sgtm_sync_off;
    VAR intnum hb_int;
    VAR num hb_seen:=0;
    VAR clock hb_clock;

    CONST num KIND_MOVE:=1;
    CONST num KIND_SYNC_MOVE:=2;
    CONST num KIND_GRIPPER:=3;
    CONST num GRIP_OPEN:=0;
    CONST num GRIP_CAGE:=1;
    CONST num GRIP_PINCH:=2;
    CONST num ERR_BAD_COMMAND:=-1;
    CONST num ERR_HEARTBEAT:=-2;

    PROC main()
        IDelete hb_int;
        CONNECT hb_int WITH sgtm_heartbeat;
        ITimer 0.5,hb_int;
        hb_seen:=host_heartbeat;
        ClkReset hb_clock;
        ClkStart hb_clock;
        WHILE TRUE DO
            WaitUntil cmd_seq<>ack_seq\PollRate:=0.04;
            IF err_code<>ERR_HEARTBEAT THEN
                err_code:=0;
                TEST cmd_kind
                CASE KIND_MOVE:
                    sgtm_move;
                CASE KIND_SYNC_MOVE:
                    sgtm_sync_move;
                CASE KIND_GRIPPER:
                    sgtm_gripper;
                DEFAULT:
                    err_code:=ERR_BAD_COMMAND;
                ENDTEST
            ENDIF
            ack_seq:=cmd_seq;
        ENDWHILE
    ENDPROC

    PROC sgtm_supervise()
        VAR num tune:=100;
        IF force_limit_n>0 THEN
            tune:=force_limit_n*tune_per_n;
            IF tune<1 tune:=1;
            IF tune>300 tune:=300;
        ENDIF
        MotionSup\On\TuneValue:=tune;
    ENDPROC

    PROC sgtm_move()
        sgtm_supervise;
        FOR i FROM 1 TO n_pts DO
            MoveAbsJ traj{i},spd{i},zn{i},sgtm_tcp;
        ENDFOR
    ERROR
        sgtm_fail ERRNO;
        RETURN;
    ENDPROC

    PROC sgtm_sync_move()
        sgtm_supervise;
        SyncMoveOn sgtm_sync_on,sgtm_tasks;
        FOR i FROM 1 TO n_pts DO
            MoveAbsJ traj{i}\ID:=i,spd{i},zn{i},sgtm_tcp;
        ENDFOR
        SyncMoveOff sgtm_sync_off;
    ERROR
        sgtm_fail ERRNO;
        SyncMoveUndo;
        RETURN;
    ENDPROC

    PROC sgtm_gripper()
        TEST grip_cmd
        CASE GRIP_OPEN:
            g_GripOut;
        CASE GRIP_CAGE:
            g_MoveTo grip_mm;
        CASE GRIP_PINCH:
            g_GripIn\holdForce:=grip_force;
        DEFAULT:
            err_code:=ERR_BAD_COMMAND;
        ENDTEST
    ERROR
        sgtm_fail ERRNO;
        RETURN;
    ENDPROC

    PROC sgtm_fail(num code)
        err_code:=code;
        IF code=ERR_COLLISION_STOP THEN
            err_code:=50204;
        ENDIF
        StopMove;
        ClearPath;
        StartMove;
    ENDPROC

    TRAP sgtm_heartbeat
        IF host_heartbeat<>hb_seen THEN
            hb_seen:=host_heartbeat;
            ClkReset hb_clock;
            ClkStart hb_clock;
        ELSEIF ClkRead(hb_clock)>heartbeat_timeout AND err_code<>ERR_HEARTBEAT THEN
            err_code:=ERR_HEARTBEAT;
            StopMove\Quick;
        ENDIF
    ENDTRAP
ENDMODULE
