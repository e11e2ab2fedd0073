; PIC18F452 six-channel servo PWM: high-priority ISR on CCP1 compare (TMR1).
;
; TMR1 runs free at Fosc/4 = 10 MHz (0.1 us per tick = 1 instruction cycle).
; CCP1 is in compare mode "software interrupt only" (CCP1M = 1010); each
; match fires this ISR, whose FIRST instruction writes the precomputed LATB
; value, so every edge has the same latency after its compare match and the
; pulse widths are exact to the cycle (+-1 cycle of interrupt latency jitter).
;
; The frame is a table of 4-byte records built by pwm.c outside the ISR, one
; record per event (frame start, each distinct falling edge, fillers):
;   [0] flags  bit0 LAST  (next event is record 0 of the next frame; swap
;                          to the pending table here if one is published)
;              bit1 SPIN  (next edge is too close for a new compare: busy
;                          wait [1] loops in the ISR, then write it)
;              bit2 FRAME (this is the frame-start event: set _pwm_frame)
;   [1] [2]    ticks from the last compare-fired event to the next event
;              (added to CCPR1), or [1] = spin loop count when SPIN
;   [3] latb   the LATB value written when this event fires
;
; Edge-to-edge cycle counts of the SPIN path (used by pwm.c, verified in gpsim):
;   after a compare-fired edge:  PWM_SPIN_FIRST + 3*count  (21: the movff edge
;                                writes in its 2nd cycle)
;   after a spin-fired edge:     PWM_SPIN_CHAIN + 3*count
;
; Saves FSR0 by hand; WREG, STATUS and BSR are restored by retfie FAST (the
; low-priority ISR, compiled by SDCC, saves its own context in software, so
; the shadow registers belong to this ISR).  BSR is never touched here.

        list    p=18f452
        #include <p18f452.inc>
        radix   dec

        global  _pwm_nextlat, _pwm_ptrl, _pwm_ptrh, _pwm_basel, _pwm_baseh
        global  _pwm_pendl, _pwm_pendh, _pwm_pend, _pwm_frame, _pwm_isr_high

pwm_acs udata_acs
_pwm_nextlat    res 1           ; LATB value for the next compare-fired edge
_pwm_ptrl       res 1           ; -> record of the next event to fire
_pwm_ptrh       res 1
_pwm_basel      res 1           ; -> record 0 of the active table
_pwm_baseh      res 1
_pwm_pendl      res 1           ; -> record 0 of the pending table
_pwm_pendh      res 1
_pwm_pend       res 1           ; nonzero: swap to pending at the next LAST
_pwm_frame      res 1           ; set at each frame start, cleared by main
pwm_flags       res 1
pwm_tmp         res 1
pwm_s0l         res 1
pwm_s0h         res 1

pwm_vec code    0x0008
        goto    _pwm_isr_high

pwm_text code
_pwm_isr_high:
        movff   _pwm_nextlat, LATB      ; EDGE (compare-fired)
        bcf     PIR1, CCP1IF, A
        movff   FSR0L, pwm_s0l
        movff   FSR0H, pwm_s0h
        movff   _pwm_ptrl, FSR0L
        movff   _pwm_ptrh, FSR0H
pwm_evt:                                ; FSR0 -> record of the event that just fired
        movf    POSTINC0, W, A          ; flags
        movwf   pwm_flags, A
        btfsc   pwm_flags, 1, A
        bra     pwm_spin
        movf    POSTINC0, W, A          ; CCPR1 += delta: compute low byte,
        addwf   CCPR1L, W, A
        movwf   pwm_tmp, A
        movf    POSTINC0, W, A
        addwfc  CCPR1H, F, A            ; write the high byte first: the
        movff   pwm_tmp, CCPR1L         ; transient value is never near TMR1
        movf    POSTINC0, W, A          ; FSR0 -> next record
        btfsc   pwm_flags, 0, A
        rcall   pwm_wrap
        movlw   3
        movff   PLUSW0, _pwm_nextlat
        movff   FSR0L, _pwm_ptrl
        movff   FSR0H, _pwm_ptrh
        btfsc   pwm_flags, 2, A
        setf    _pwm_frame, A
        movff   pwm_s0l, FSR0L
        movff   pwm_s0h, FSR0H
        retfie  FAST

pwm_wrap:                               ; end of frame: next is record 0
        movf    _pwm_pend, W, A
        bz      pwm_wrap1
        movff   _pwm_pendl, _pwm_basel
        movff   _pwm_pendh, _pwm_baseh
        clrf    _pwm_pend, A
pwm_wrap1:
        movff   _pwm_basel, FSR0L
        movff   _pwm_baseh, FSR0H
        return

pwm_spin:                               ; [flags][count][-][latb]
        movf    POSTINC0, W, A
        movwf   pwm_tmp, A
        movf    POSTINC0, W, A
        movf    POSTINC0, W, A          ; FSR0 -> next record
        movlw   3
        movf    PLUSW0, W, A            ; W = its latb
pwm_spin_loop:
        decfsz  pwm_tmp, F, A
        bra     pwm_spin_loop
        movwf   LATB, A                 ; EDGE (spin-fired)
        bra     pwm_evt

        end
